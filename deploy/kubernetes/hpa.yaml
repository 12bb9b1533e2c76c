# More daemons when the sessions per pod pass what one pod serves well. The metric is the daemon's
# gauge surlens_sessions_active (/metrics), which the cluster must expose to the HPA as a pods
# metric (for example with prometheus-adapter). Capacity measured (docs/BENCHMARKS.md, "Streamed
# frames"): one H200 served 32 sessions of 1920x1080 frames at 59 frames/s each with p99 36 ms; the
# target, 24, keeps a quarter of that in hand (the CPU overlay sets its own). Scale-down waits:
# removing a pod ends its sessions, which then reconnect elsewhere.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: surlens
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: StatefulSet
    name: surlens
  minReplicas: 2
  maxReplicas: 16
  metrics:
    - type: Pods
      pods:
        metric:
          name: surlens_sessions_active
        target:
          type: AverageValue
          averageValue: "24"
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 900
      policies:
        - {type: Pods, value: 1, periodSeconds: 300}
