# Voluntary disruptions (node drains, upgrades) take one daemon at a time: its sessions reconnect
# to the others while it drains.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: surlens
spec:
  maxUnavailable: 1
  selector:
    matchLabels: {app.kubernetes.io/name: surlens}
