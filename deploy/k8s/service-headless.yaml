# Client-side balancing: DNS answers with every ready pod's address, and a gRPC client with the
# round_robin policy spreads its calls over all of them, per call, re-resolving as pods come
# and go:  dns:///graspd-headless.graspd.svc.cluster.local:50051
apiVersion: v1
kind: Service
metadata:
  name: graspd-headless
  labels:
    app.kubernetes.io/name: graspd
spec:
  clusterIP: None
  # Only ready pods: a draining pod (NOT_SERVING) leaves the answer.
  publishNotReadyAddresses: false
  selector:
    app.kubernetes.io/name: graspd
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: kubernetes.io/h2c
