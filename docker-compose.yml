# One image for every service. Until the platform issue adds `server` and `worker`, the only service runs the
# fast training benchmark and writes its clip to the shared `data` volume. Docker does not run on the
# development machines; this file is kept minimal and correct for machines that have it.
services:
  bench:
    build: .
    command: ["bench", "train", "--preset", "fast", "--task", "posture", "--video", "/data/fast_posture.webm"]
    volumes:
      - data:/data
volumes:
  data:
