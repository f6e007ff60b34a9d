apiVersion: v1
kind: Namespace
metadata:
  name: graspd
  labels:
    # The pods run as non-root with a read-only root filesystem and no capabilities.
    pod-security.kubernetes.io/enforce: restricted
