# Registered robots, shared by every replica and kept across restarts: one volume that all pods
# mount at once, so it must be ReadWriteMany (NFS, CephFS, Azure Files, EFS, Filestore, …).
# Set storageClassName to such a class on your cluster. A fixed fleet can instead ship its
# robots in the image's robots/ (or a ConfigMap mounted over /opt/graspd/robots).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: graspd-robot-store
  labels:
    app.kubernetes.io/name: graspd
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 1Gi
