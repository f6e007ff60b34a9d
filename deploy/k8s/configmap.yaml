# graspd's configuration, as the environment of every replica (envFrom in deployment.yaml).
# Any `graspd serve` setting has a GRASPD_… variable (graspd serve --help). Pods read it at
# start: roll the Deployment after a change (kubectl rollout restart deployment/graspd).
apiVersion: v1
kind: ConfigMap
metadata:
  name: graspd-config
  labels:
    app.kubernetes.io/name: graspd
data:
  GRASPD_LISTEN: "0.0.0.0:50051"
  GRASPD_METRICS_LISTEN: "0.0.0.0:9090"
  GRASPD_LOG_FORMAT: json
  GRASPD_LOG: info
  GRASPD_DEVICE: cpu
  GRASPD_TORCH_THREADS: "1"
  GRASPD_CONCURRENCY_LIMIT: "64"
  GRASPD_REQUEST_TIMEOUT_SECS: "30"
  # The drain after SIGTERM; terminationGracePeriodSeconds covers it plus the preStop pause.
  GRASPD_SHUTDOWN_GRACE_SECS: "20"
  # Registered robots: every replica reads through on a miss and writes registrations here
  # (the robot-store volume, mounted at this path).
  GRASPD_ROBOT_STORE: /var/lib/graspd/robots
