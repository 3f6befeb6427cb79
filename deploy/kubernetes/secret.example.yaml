# Not applied by the kustomization: create the real one out of band, e.g.
#   kubectl -n sim create secret generic sim-secrets \
#     --from-literal=internal-secret=$(head -c 32 /dev/urandom | base64) \
#     --from-literal=bootstrap-token=... \
#     --from-literal=database-url=postgres://sim:...@postgis:5432/sim
apiVersion: v1
kind: Secret
metadata:
  name: sim-secrets
type: Opaque
stringData:
  internal-secret: change-me
  bootstrap-token: change-me
  database-url: postgres://sim:sim@postgis:5432/sim
