apiVersion: apps/v1
kind: Deployment
metadata:
  name: graspd
  labels:
    app.kubernetes.io/name: graspd
    app.kubernetes.io/component: server
spec:
  # The HorizontalPodAutoscaler (hpa.yaml) owns the count once it runs.
  replicas: 3
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: graspd
      app.kubernetes.io/component: server
  strategy:
    type: RollingUpdate
    rollingUpdate:
      # A new pod is ready before an old one goes: capacity never drops during a rollout.
      maxSurge: 1
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: graspd
        app.kubernetes.io/component: server
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9090"
        prometheus.io/path: /metrics
    spec:
      # preStop pause (5 s) + drain (GRASPD_SHUTDOWN_GRACE_SECS, 20 s) + margin.
      terminationGracePeriodSeconds: 35
      automountServiceAccountToken: false
      enableServiceLinks: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: graspd
              app.kubernetes.io/component: server
      containers:
        - name: graspd
          image: graspd
          imagePullPolicy: IfNotPresent
          args: ["serve"]
          envFrom:
            - configMapRef:
                name: graspd-config
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: metrics
              containerPort: 9090
              protocol: TCP
          # Start-up: models and robots load in about a second; allow 30.
          startupProbe:
            grpc:
              port: 50051
              service: graspd.v1.GraspPlanner
            periodSeconds: 1
            failureThreshold: 30
          # Ready while the planner service is SERVING: it turns NOT_SERVING when a drain
          # starts, so the pod leaves the Service's endpoints before it stops.
          readinessProbe:
            grpc:
              port: 50051
              service: graspd.v1.GraspPlanner
            periodSeconds: 2
            timeoutSeconds: 1
            failureThreshold: 1
            successThreshold: 1
          # Alive while the server answers at all (the whole server stays SERVING during a
          # drain, so a draining pod is not restarted).
          livenessProbe:
            grpc:
              port: 50051
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          lifecycle:
            # Endpoints and client-side balancers learn of a terminating pod asynchronously:
            # keep serving new calls for 5 s, then SIGTERM starts the drain.
            preStop:
              exec:
                command: ["sleep", "5"]
          resources:
            requests:
              cpu: 500m
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            runAsNonRoot: true
            capabilities:
              drop: [ALL]
          volumeMounts:
            - name: robot-store
              mountPath: /var/lib/graspd/robots
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: robot-store
          persistentVolumeClaim:
            claimName: graspd-robot-store
        - name: tmp
          emptyDir:
            medium: Memory
            sizeLimit: 64Mi
