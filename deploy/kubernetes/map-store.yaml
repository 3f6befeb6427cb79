apiVersion: apps/v1
kind: Deployment
metadata:
  name: map-store
  labels: { app.kubernetes.io/name: map-store, app.kubernetes.io/part-of: sim }
spec:
  replicas: 1
  # The object volume is ReadWriteOnce: never two pods at once.
  strategy: { type: Recreate }
  selector:
    matchLabels: { app.kubernetes.io/name: map-store }
  template:
    metadata:
      labels: { app.kubernetes.io/name: map-store, app.kubernetes.io/part-of: sim }
    spec:
      securityContext: { runAsNonRoot: true, runAsUser: 10001, fsGroup: 10001 }
      # Graceful shutdown drains in-flight RPCs (SIM_SHUTDOWN_GRACE_SECS).
      terminationGracePeriodSeconds: 30
      containers:
        - name: map-store
          image: sim/map-store
          ports:
            - { name: grpc, containerPort: 50052 }
          envFrom:
            - configMapRef: { name: sim-config }
          env:
            - name: SIM_INTERNAL_SECRET
              valueFrom: { secretKeyRef: { name: sim-secrets, key: internal-secret } }
            - name: SIM_DATABASE_URL
              valueFrom: { secretKeyRef: { name: sim-secrets, key: database-url } }
          # grpc.health.v1 of the service itself (Kubernetes >= 1.24).
          readinessProbe:
            grpc: { port: 50052 }
            periodSeconds: 5
          livenessProbe:
            grpc: { port: 50052 }
            initialDelaySeconds: 10
            periodSeconds: 20
          # Peak RSS 55 MiB running the demo from the release image (tests/tests/images.rs
          # checks the peak stays under the request; BENCHMARKS.md, images); the limit
          # leaves room for the largest requests the service accepts.
          resources:
            requests: { cpu: "500m", memory: 128Mi }
            limits: { memory: 512Mi }
          securityContext: { allowPrivilegeEscalation: false, readOnlyRootFilesystem: true }
          volumeMounts:
            - { name: objects, mountPath: /var/lib/sim/objects }
      volumes:
        - name: objects
          persistentVolumeClaim: { claimName: sim-objects }
---
apiVersion: v1
kind: Service
metadata:
  name: map-store
  labels: { app.kubernetes.io/name: map-store, app.kubernetes.io/part-of: sim }
spec:
  selector: { app.kubernetes.io/name: map-store }
  ports:
    - { name: grpc, port: 50052, targetPort: grpc, appProtocol: kubernetes.io/h2c }
---
# Large map assets (meshes, point clouds, panoramas). One map-store replica
# writes here; use ReadWriteMany storage before scaling it out.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: sim-objects
spec:
  accessModes: [ReadWriteOnce]
  resources:
    requests: { storage: 50Gi }
