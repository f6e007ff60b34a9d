apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: graspd
  labels:
    app.kubernetes.io/name: graspd
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: graspd
  minReplicas: 3
  maxReplicas: 12
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleUp:
      stabilizationWindowSeconds: 0
      policies:
        - type: Pods
          value: 3
          periodSeconds: 60
    scaleDown:
      # Planning load comes in bursts (a cell's pick cycle): scale down slowly.
      stabilizationWindowSeconds: 300
      policies:
        - type: Pods
          value: 1
          periodSeconds: 60
