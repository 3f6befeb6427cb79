apiVersion: apps/v1
kind: Deployment
metadata:
  name: gateway
  labels: { app.kubernetes.io/name: gateway, app.kubernetes.io/part-of: sim }
spec:
  replicas: 2
  selector:
    matchLabels: { app.kubernetes.io/name: gateway }
  template:
    metadata:
      labels: { app.kubernetes.io/name: gateway, app.kubernetes.io/part-of: sim }
    spec:
      securityContext: { runAsNonRoot: true, runAsUser: 10001, fsGroup: 10001 }
      # Graceful shutdown drains in-flight RPCs (SIM_SHUTDOWN_GRACE_SECS).
      terminationGracePeriodSeconds: 30
      containers:
        - name: gateway
          image: sim/gateway
          ports:
            - { name: grpc, containerPort: 50051 }
          envFrom:
            - configMapRef: { name: sim-config }
          env:
            - name: SIM_INTERNAL_SECRET
              valueFrom: { secretKeyRef: { name: sim-secrets, key: internal-secret } }
            - name: SIM_BOOTSTRAP_TOKEN
              valueFrom: { secretKeyRef: { name: sim-secrets, key: bootstrap-token } }
            - name: SIM_DATABASE_URL
              valueFrom: { secretKeyRef: { name: sim-secrets, key: database-url } }
          # grpc.health.v1 of the service itself (Kubernetes >= 1.24).
          readinessProbe:
            grpc: { port: 50051 }
            periodSeconds: 5
          livenessProbe:
            grpc: { port: 50051 }
            initialDelaySeconds: 10
            periodSeconds: 20
          # Peak RSS 30 MiB running the demo from the release image (tests/tests/images.rs
          # checks the peak stays under the request; BENCHMARKS.md, images); the limit
          # leaves room for the largest requests the service accepts.
          resources:
            requests: { cpu: "500m", memory: 64Mi }
            limits: { memory: 256Mi }
          securityContext: { allowPrivilegeEscalation: false, readOnlyRootFilesystem: true }
---
apiVersion: v1
kind: Service
metadata:
  name: gateway
  labels: { app.kubernetes.io/name: gateway, app.kubernetes.io/part-of: sim }
spec:
  selector: { app.kubernetes.io/name: gateway }
  ports:
    - { name: grpc, port: 50051, targetPort: grpc, appProtocol: kubernetes.io/h2c }
  # The one endpoint devices and clients call; put an ingress or a cloud load
  # balancer with HTTP/2 in front of it.
  type: LoadBalancer
