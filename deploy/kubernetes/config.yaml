# Settings every SIM service reads (names: crates/sim-kit/src/env.rs).
apiVersion: v1
kind: ConfigMap
metadata:
  name: sim-config
data:
  SIM_LOG_FORMAT: json
  SIM_MAP_STORE_URL: http://map-store:50052
  SIM_LOCALIZATION_URL: http://localization:50053
  SIM_SEGMENTATION_URL: http://segmentation:50054
  SIM_SESSION_URL: http://session:50055
  SIM_NATS_URL: nats://nats:4222
