# ocqs on one host: Redis, two API replicas sharing it, one viewer process following it, and
# nginx in front of the viewer checking the key (README.md, "Deploying").
#   OCQS_API_KEYS=key1,key2 OCQS_VIEWER_KEY=key1 docker compose up --build
#   API:    http://HOST:8001 and http://HOST:8002 (Authorization: Bearer KEY; put a load balancer in front)
#   viewer: http://HOST:8080 through nginx (Authorization: Bearer $OCQS_VIEWER_KEY)
# Serve the keys over TLS only: terminate it in front of these ports.

x-ocqs: &ocqs
  build: .
  image: ocqs:latest
  restart: unless-stopped
  depends_on:
    redis:
      condition: service_healthy

x-ocqs-env: &ocqs-env
  OCQS_STORE_URL: redis://redis:6379/0
  OCQS_API_KEYS: ${OCQS_API_KEYS:?set OCQS_API_KEYS to one or more comma-separated API keys}
  OCQS_STORE_TTL: ${OCQS_STORE_TTL:-604800}
  OCQS_STORED_PLANS: ${OCQS_STORED_PLANS:-1000}
  OCQS_HOST: 0.0.0.0
  OCQS_PORT: "8000"

services:
  redis:
    image: redis:7-alpine
    # appendonly: the plans outlive a restart of Redis; they still expire after OCQS_STORE_TTL
    command: ["redis-server", "--appendonly", "yes", "--save", ""]
    restart: unless-stopped
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10

  api-1:
    <<: *ocqs
    environment:
      <<: *ocqs-env
      OCQS_VIEWER: "false"
    ports:
      - "8001:8000"

  api-2:
    <<: *ocqs
    environment:
      <<: *ocqs-env
      OCQS_VIEWER: "false"
    ports:
      - "8002:8000"

  # One viewer for every replica's plans: it follows the store. Its ports are not published:
  # nginx (below) is the only way in. OCQS_ALLOW_OPEN=1 lets the viewer bind the container's
  # network (it has no access control of its own); the API keys still guard its API port.
  viewer:
    <<: *ocqs
    environment:
      <<: *ocqs-env
      OCQS_VIEWER: "true"
      OCQS_VIEWER_FOLLOW: "true"
      OCQS_VIEWER_EXAMPLE: "false"
      OCQS_VIEWER_HOST: 0.0.0.0
      OCQS_VIEWER_PORT: "8080"
      OCQS_ALLOW_OPEN: "1"
    expose:
      - "8000"
      - "8080"

  viewer-proxy:
    image: nginx:1.27-alpine
    restart: unless-stopped
    depends_on:
      - viewer
    environment:
      OCQS_VIEWER_KEY: ${OCQS_VIEWER_KEY:?set OCQS_VIEWER_KEY to the key the viewer asks for}
    volumes:
      # the nginx image fills ${OCQS_VIEWER_KEY} in from the environment at start
      - ./deploy/viewer-proxy.conf.template:/etc/nginx/templates/default.conf.template:ro
    ports:
      - "8080:8080"

volumes:
  redis-data:
