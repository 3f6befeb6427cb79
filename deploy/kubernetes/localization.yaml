apiVersion: apps/v1
kind: Deployment
metadata:
  name: localization
  labels: { app.kubernetes.io/name: localization, app.kubernetes.io/part-of: sim }
spec:
  replicas: 2
  selector:
    matchLabels: { app.kubernetes.io/name: localization }
  template:
    metadata:
      labels: { app.kubernetes.io/name: localization, app.kubernetes.io/part-of: sim }
    spec:
      securityContext: { runAsNonRoot: true, runAsUser: 10001, fsGroup: 10001 }
      # Graceful shutdown drains in-flight RPCs (SIM_SHUTDOWN_GRACE_SECS).
      terminationGracePeriodSeconds: 30
      containers:
        - name: localization
          image: sim/localization
          ports:
            - { name: grpc, containerPort: 50053 }
          envFrom:
            - configMapRef: { name: sim-config }
          env:
            - name: SIM_INTERNAL_SECRET
              valueFrom: { secretKeyRef: { name: sim-secrets, key: internal-secret } }
          # grpc.health.v1 of the service itself (Kubernetes >= 1.24).
          readinessProbe:
            grpc: { port: 50053 }
            periodSeconds: 5
          livenessProbe:
            grpc: { port: 50053 }
            initialDelaySeconds: 10
            periodSeconds: 20
          # Peak RSS 133 MiB running the demo from the release image (tests/tests/images.rs
          # checks the peak stays under the request; BENCHMARKS.md, images); the limit
          # leaves room for the largest requests the service accepts.
          resources:
            requests: { cpu: "1", memory: 384Mi }
            limits: { memory: 2Gi }
          securityContext: { allowPrivilegeEscalation: false, readOnlyRootFilesystem: true }
          # The learned models (xfeat/, crack_unet/, ...: the models directory) at
          # the image's SIM_MODELS_DIR.
          volumeMounts:
            - { name: models, mountPath: /opt/sim/models, readOnly: true }
      volumes:
        - name: models
          persistentVolumeClaim: { claimName: sim-models, readOnly: true }
---
apiVersion: v1
kind: Service
metadata:
  name: localization
  labels: { app.kubernetes.io/name: localization, app.kubernetes.io/part-of: sim }
spec:
  selector: { app.kubernetes.io/name: localization }
  ports:
    - { name: grpc, port: 50053, targetPort: grpc, appProtocol: kubernetes.io/h2c }
---
# The models directory, read by localization and segmentation: a volume holding
# the models (xfeat/, xfeat_lighterglue/, crack_unet/), e.g. an NFS export.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: sim-models
spec:
  accessModes: [ReadOnlyMany]
  resources:
    requests: { storage: 1Gi }
