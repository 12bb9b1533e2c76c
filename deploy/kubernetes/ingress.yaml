# The viewer from outside, over TLS (the certificate in the Secret surlens-tls), with each browser
# kept on one pod: ingress-nginx's cookie affinity. A WebSocket session's state (its volume, view
# and frames in flight) is in its pod; when that pod goes, the viewer reconnects, the cookie names
# a pod that is gone and the controller picks another. The view comes back there only if that pod
# can have the volume (the same data root, or the PACS: volume ids are content addresses); each
# pod's store is its own. Not yet proven end to end (docs/DEPLOY.md, "Not done yet").
# Long read/send timeouts: a WebSocket is idle between camera moves.
apiVersion: networking.k8s.io/v1
kind: Ingress
metadata:
  name: surlens
  annotations:
    nginx.ingress.kubernetes.io/affinity: cookie
    nginx.ingress.kubernetes.io/affinity-mode: persistent
    nginx.ingress.kubernetes.io/session-cookie-name: surlens-pod
    nginx.ingress.kubernetes.io/session-cookie-max-age: "43200"
    nginx.ingress.kubernetes.io/proxy-read-timeout: "3600"
    nginx.ingress.kubernetes.io/proxy-send-timeout: "3600"
    nginx.ingress.kubernetes.io/proxy-body-size: 2g
spec:
  ingressClassName: nginx
  tls:
    - hosts: [surlens.example.org]
      secretName: surlens-tls
  rules:
    - host: surlens.example.org
      http:
        paths:
          - path: /
            pathType: Prefix
            backend:
              service:
                name: surlens
                port: {name: http}
