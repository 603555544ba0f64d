# One virtual IP for clients behind an HTTP/2-aware proxy or mesh, which
# balances per request...
apiVersion: v1
kind: Service
metadata:
  name: graspd
spec:
  selector:
    app.kubernetes.io/component: planner
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: kubernetes.io/h2c
---
# ...and a headless one for client-side balancing: its DNS name resolves to
# every ready pod (a plain gRPC connection to the ClusterIP would pin one).
apiVersion: v1
kind: Service
metadata:
  name: graspd-headless
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/component: planner
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: kubernetes.io/h2c
