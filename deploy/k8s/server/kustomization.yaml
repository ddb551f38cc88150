# The alicebench server on Kubernetes: one replica (SQLite has one writer), its database on a
# PersistentVolumeClaim, a Service for the CLI, the workers and the regression CronJob, the
# config from a ConfigMap, the TLS key pair and the token file from Secrets the operator makes
# (docs/scale-out.md, "Kubernetes"):
#   kubectl create secret tls alicebench-tls --cert=server.pem --key=server.key
#   kubectl create secret generic alicebench-tokens --from-file=tokens=tokens.txt
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - statefulset.yaml
  - service.yaml
configMapGenerator:
  - name: alicebench-server-config
    files:
      - server.toml
