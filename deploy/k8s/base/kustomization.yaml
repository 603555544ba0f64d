# graspd on Kubernetes: kubectl apply -k deploy/k8s/overlays/example
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/name: graspd
      app.kubernetes.io/part-of: graspd
    includeSelectors: true
resources:
  - deployment.yaml
  - service.yaml
  - hpa.yaml
  - pdb.yaml
  - networkpolicy.yaml
configMapGenerator:
  - name: graspd-config
    files:
      - graspd.toml
