"""Helpers shared by the tests: plans (the PUMA case, the verifier gate) and browser (a served
page, Debian's chromium, screenshots)."""
