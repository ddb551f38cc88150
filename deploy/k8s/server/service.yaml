# The server's address inside the cluster: alicebench-server:7340 (what the workers, the CLI
# and the regression CronJob dial).
apiVersion: v1
kind: Service
metadata:
  name: alicebench-server
  labels:
    app.kubernetes.io/name: alicebench
    app.kubernetes.io/component: server
spec:
  selector:
    app.kubernetes.io/name: alicebench
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 7340
      targetPort: grpc
      protocol: TCP
