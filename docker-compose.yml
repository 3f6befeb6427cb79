# The SIM backend as containers: PostGIS, NATS (JetStream) and the five services.
#   SIM_INTERNAL_SECRET=... SIM_BOOTSTRAP_TOKEN=... docker compose up --build
# Image tags are the workspace version (Cargo.toml), as scripts/images tags them.
# The environment below is the one source of truth: tests/tests/images.rs runs
# the stack from the images with exactly these variables (hosts and ports mapped).
# The learned models are data: set SIM_MODELS_DIR to their directory.
# Health checks call each service's own grpc.health.v1 (`<binary> probe`).
version: "3.8"

x-service: &service
  restart: unless-stopped
  environment: &env
    SIM_LOG_FORMAT: json
    SIM_INTERNAL_SECRET: ${SIM_INTERNAL_SECRET:?set SIM_INTERNAL_SECRET}
    SIM_DATABASE_URL: postgres://sim:sim@postgis:5432/sim
    SIM_MAP_STORE_URL: http://map-store:50052

services:
  postgis:
    image: postgis/postgis:15-3.3
    environment:
      POSTGRES_USER: sim
      POSTGRES_PASSWORD: sim
      POSTGRES_DB: sim
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U sim -d sim"]
      interval: 5s
      timeout: 3s
      retries: 20

  nats:
    image: nats:2.10
    command: ["-js", "-sd", "/data"]
    volumes:
      - natsdata:/data

  map-store:
    <<: *service
    image: sim/map-store:0.1.0
    build: { context: ., dockerfile: deploy/Dockerfile, target: map-store }
    environment:
      <<: *env
      SIM_MAP_STORE_ADDR: 0.0.0.0:50052
      SIM_OBJECT_STORE: /var/lib/sim/objects
    volumes:
      - objects:/var/lib/sim/objects
    depends_on:
      postgis: { condition: service_healthy }
    healthcheck: &grpc-health
      test: ["CMD", "/usr/local/bin/sim-map-store", "probe"]
      interval: 10s
      timeout: 3s
      retries: 5

  localization:
    <<: *service
    image: sim/localization:0.1.0
    build: { context: ., dockerfile: deploy/Dockerfile, target: localization }
    environment:
      <<: *env
      SIM_LOCALIZATION_ADDR: 0.0.0.0:50053
      # Live sessions are told of new panoramas and recomputed alignments.
      SIM_SESSION_URL: http://session:50055
    volumes: &models
      - ${SIM_MODELS_DIR:-../shared/models}:/opt/sim/models:ro
    depends_on: [map-store, session]
    healthcheck:
      <<: *grpc-health
      test: ["CMD", "/usr/local/bin/sim-localization", "probe"]

  segmentation:
    <<: *service
    image: sim/segmentation:0.1.0
    build: { context: ., dockerfile: deploy/Dockerfile, target: segmentation }
    environment:
      <<: *env
      SIM_SEGMENTATION_ADDR: 0.0.0.0:50054
    volumes: *models
    depends_on: [map-store]
    healthcheck:
      <<: *grpc-health
      test: ["CMD", "/usr/local/bin/sim-segmentation", "probe"]

  session:
    <<: *service
    image: sim/session:0.1.0
    build: { context: ., dockerfile: deploy/Dockerfile, target: session }
    environment:
      <<: *env
      SIM_SESSION_ADDR: 0.0.0.0:50055
      SIM_NATS_URL: nats://nats:4222
    depends_on: [map-store, nats]
    healthcheck:
      <<: *grpc-health
      test: ["CMD", "/usr/local/bin/sim-session", "probe"]

  gateway:
    <<: *service
    image: sim/gateway:0.1.0
    build: { context: ., dockerfile: deploy/Dockerfile, target: gateway }
    environment:
      <<: *env
      SIM_GATEWAY_ADDR: 0.0.0.0:50051
      SIM_BOOTSTRAP_TOKEN: ${SIM_BOOTSTRAP_TOKEN:?set SIM_BOOTSTRAP_TOKEN}
      SIM_LOCALIZATION_URL: http://localization:50053
      SIM_SEGMENTATION_URL: http://segmentation:50054
      SIM_SESSION_URL: http://session:50055
    ports:
      - "50051:50051"
    depends_on: [map-store, localization, segmentation, session]
    healthcheck:
      <<: *grpc-health
      test: ["CMD", "/usr/local/bin/sim-gateway", "probe"]

volumes:
  pgdata:
  natsdata:
  objects:
