# Robots' clients (pods labelled graspd-client: "true") and the monitoring
# namespace reach port 50051; graspd itself needs no egress.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: graspd
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/component: planner
  policyTypes: ["Ingress", "Egress"]
  ingress:
    - from:
        - podSelector:
            matchLabels:
              graspd-client: "true"
        - namespaceSelector:
            matchLabels:
              kubernetes.io/metadata.name: monitoring
      ports:
        - port: 50051
          protocol: TCP
  egress: []
