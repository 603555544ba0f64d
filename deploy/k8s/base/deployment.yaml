apiVersion: apps/v1
kind: Deployment
metadata:
  name: graspd
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/component: planner
  template:
    metadata:
      labels:
        app.kubernetes.io/component: planner
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "50051"
        prometheus.io/path: /metrics
    spec:
      # Above graspd's drain (it answers what it admitted, plans take
      # milliseconds) plus the preStop pause below.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/component: planner
      containers:
        - name: graspd
          image: graspd:latest
          args: ["serve", "--config", "/etc/graspd/graspd.toml"]
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
          env:
            - name: RUST_LOG
              value: info
          # Readiness is the planner service's health: it goes NOT_SERVING
          # at SIGTERM, before the drain. Liveness is the server's ("").
          readinessProbe:
            grpc:
              port: 50051
              service: grasp.v1.GraspPlanner
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            grpc:
              port: 50051
            initialDelaySeconds: 5
            periodSeconds: 10
            failureThreshold: 3
          lifecycle:
            # Let the endpoint removal reach the load balancers before the
            # drain starts.
            preStop:
              sleep:
                seconds: 5
          # graspd sizes its planner pool from the CPUs it may use: Rust's
          # available_parallelism follows the cgroup quota this limit sets.
          resources:
            requests:
              cpu: "1"
              memory: 256Mi
            limits:
              cpu: "2"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: config
              mountPath: /etc/graspd
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: graspd-config
