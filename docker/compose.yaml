# docker compose -f docker/compose.yaml up --build
# The daemon on http://127.0.0.1:8080/ (browser) and 127.0.0.1:50051 (gRPC), volumes kept in the
# named volume `surlens-state`. With an NVIDIA GPU and the NVIDIA container toolkit installed,
# build with SURLENS_CUDA=1 and keep the `deploy` block: the daemon then picks the CUDA backend
# (`--backend auto`). Without a GPU, delete the `deploy` block (compose refuses a device request it
# cannot satisfy) and the CPU backend renders the same images.
services:
  surlens:
    build:
      context: ..
      dockerfile: docker/Dockerfile
      args:
        SURLENS_CUDA: "${SURLENS_CUDA:-0}"
    image: surlens:latest
    ports:
      - "127.0.0.1:8080:8080"
      - "127.0.0.1:50051:50051"
    volumes:
      - surlens-state:/var/lib/surlens
      # Your own scans, read-only, loadable as "scans/<file>":
      # - /srv/scans:/opt/surlens/data/scans:ro
    environment:
      SURLENS_BACKEND: auto
      # A token for every client (uncomment the secret below as well):
      # SURLENS_TOKEN_FILE: /run/secrets/surlens_token
    # secrets: [surlens_token]
    stop_signal: SIGTERM
    stop_grace_period: 15s   # the daemon drains running frames for up to 10 s
    restart: unless-stopped
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu]

volumes:
  surlens-state:

# secrets:
#   surlens_token:
#     file: ./surlens_token.txt
