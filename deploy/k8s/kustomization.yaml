# graspd on Kubernetes: kubectl apply -k deploy/k8s   (or: kustomize build deploy/k8s)
# Change the image here (a registry your cluster pulls from) and the settings in configmap.yaml.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: graspd
resources:
  - namespace.yaml
  - configmap.yaml
  - robot-store.yaml
  - deployment.yaml
  - service.yaml
  - service-headless.yaml
  - hpa.yaml
  - pdb.yaml
images:
  - name: graspd
    newName: registry.example.com/graspd
    newTag: "0.1.0"
