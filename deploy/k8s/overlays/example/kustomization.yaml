# An example overlay: a namespace, the image from your registry, three
# replicas to start with, more memory for large clouds.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: robots
resources:
  - ../../base
images:
  - name: graspd
    newName: registry.example.com/graspd
    newTag: "0.1.0"
patches:
  - target:
      kind: Deployment
      name: graspd
    patch: |-
      - op: replace
        path: /spec/replicas
        value: 3
      - op: replace
        path: /spec/template/spec/containers/0/resources/limits/memory
        value: 2Gi
  - target:
      kind: HorizontalPodAutoscaler
      name: graspd
    patch: |-
      - op: replace
        path: /spec/minReplicas
        value: 3
