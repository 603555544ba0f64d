apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: graspd
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/component: planner
