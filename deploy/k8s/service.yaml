# One virtual IP for every ready replica. kube-proxy balances per TCP connection, and a gRPC
# client keeps one HTTP/2 connection: behind this Service alone one client sticks to one pod.
# For per-call balancing use service-headless.yaml (client-side round_robin), a service mesh,
# or an ingress that speaks gRPC (appProtocol tells gateways it is h2c).
apiVersion: v1
kind: Service
metadata:
  name: graspd
  labels:
    app.kubernetes.io/name: graspd
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: graspd
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: kubernetes.io/h2c
    - name: metrics
      port: 9090
      targetPort: metrics
      protocol: TCP
