# hadolint settings for the Dockerfile (run: hadolint Dockerfile).
failure-threshold: info
ignored:
  # apt packages in the build stage follow the base image's Debian release; pinning exact Debian
  # revisions breaks the build at every point release without making the wheel more reproducible.
  - DL3008
