# The daemons behind one address: HTTP (the viewer, /ws, /healthz, /metrics) and gRPC (PACS and
# research integrations inside the cluster). A WebSocket session lives in one pod; the Ingress
# keeps a browser on its pod (cookie affinity), and gRPC callers that stream keep their channel.
apiVersion: v1
kind: Service
metadata:
  name: surlens
  labels: {app.kubernetes.io/name: surlens}
spec:
  selector: {app.kubernetes.io/name: surlens}
  ports:
    - {name: http, port: 8080, targetPort: http}
    - {name: grpc, port: 50051, targetPort: grpc}
---
# The StatefulSet's governing Service: one DNS name per pod (surlens-0.surlens-pods...).
apiVersion: v1
kind: Service
metadata:
  name: surlens-pods
  labels: {app.kubernetes.io/name: surlens}
spec:
  clusterIP: None
  selector: {app.kubernetes.io/name: surlens}
  ports:
    - {name: http, port: 8080, targetPort: http}
