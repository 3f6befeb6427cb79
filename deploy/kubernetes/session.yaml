apiVersion: apps/v1
kind: Deployment
metadata:
  name: session
  labels: { app.kubernetes.io/name: session, app.kubernetes.io/part-of: sim }
spec:
  replicas: 2
  selector:
    matchLabels: { app.kubernetes.io/name: session }
  template:
    metadata:
      labels: { app.kubernetes.io/name: session, app.kubernetes.io/part-of: sim }
    spec:
      securityContext: { runAsNonRoot: true, runAsUser: 10001, fsGroup: 10001 }
      # Graceful shutdown drains in-flight RPCs (SIM_SHUTDOWN_GRACE_SECS).
      terminationGracePeriodSeconds: 30
      containers:
        - name: session
          image: sim/session
          ports:
            - { name: grpc, containerPort: 50055 }
          envFrom:
            - configMapRef: { name: sim-config }
          env:
            - name: SIM_INTERNAL_SECRET
              valueFrom: { secretKeyRef: { name: sim-secrets, key: internal-secret } }
            # Replicas of one session fan out over NATS JetStream.
          # grpc.health.v1 of the service itself (Kubernetes >= 1.24).
          readinessProbe:
            grpc: { port: 50055 }
            periodSeconds: 5
          livenessProbe:
            grpc: { port: 50055 }
            initialDelaySeconds: 10
            periodSeconds: 20
          # Peak RSS 31 MiB running the demo from the release image (tests/tests/images.rs
          # checks the peak stays under the request; BENCHMARKS.md, images); the limit
          # leaves room for the largest requests the service accepts.
          resources:
            requests: { cpu: "500m", memory: 64Mi }
            limits: { memory: 512Mi }
          securityContext: { allowPrivilegeEscalation: false, readOnlyRootFilesystem: true }
---
apiVersion: v1
kind: Service
metadata:
  name: session
  labels: { app.kubernetes.io/name: session, app.kubernetes.io/part-of: sim }
spec:
  selector: { app.kubernetes.io/name: session }
  ports:
    - { name: grpc, port: 50055, targetPort: grpc, appProtocol: kubernetes.io/h2c }
