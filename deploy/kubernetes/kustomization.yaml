# SurLens on Kubernetes: plain manifests, assembled with `kubectl apply -k deploy/kubernetes`
# (kustomize is built into kubectl). docs/DEPLOY.md says what each part is for and what the
# cluster must provide. Validated offline by tests/k8s/validate.mjs (CTest
# Kubernetes.ManifestsValidate) against the Kubernetes API schemas.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: surlens
resources:
  - namespace.yaml
  - configmap-pacs.yaml
  - statefulset.yaml
  - service.yaml
  - ingress.yaml
  - pdb.yaml
  - hpa.yaml
