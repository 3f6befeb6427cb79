# The SIM backend on Kubernetes:  kubectl apply -k deploy/kubernetes
# Needs, in namespace `sim`: a Secret `sim-secrets` (keys internal-secret,
# bootstrap-token, database-url; see secret.example.yaml), a PostgreSQL 15 +
# PostGIS 3 database and a NATS server with JetStream (`nats` Service, e.g. the
# official Helm chart). Images are built from deploy/Dockerfile, one target each:
#   docker build -f deploy/Dockerfile --target gateway -t sim/gateway .
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: sim
resources:
  - namespace.yaml
  - config.yaml
  - map-store.yaml
  - localization.yaml
  - segmentation.yaml
  - session.yaml
  - gateway.yaml
images:
  - { name: sim/gateway, newTag: "0.1.0" }
  - { name: sim/map-store, newTag: "0.1.0" }
  - { name: sim/localization, newTag: "0.1.0" }
  - { name: sim/segmentation, newTag: "0.1.0" }
  - { name: sim/session, newTag: "0.1.0" }
