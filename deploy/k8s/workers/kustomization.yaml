# alicebench workers as a Deployment: long-lived, scaled by replicas (kubectl scale
# deployment/alicebench-worker --replicas=N). Each pod leases tasks from alicebench-server:7340
# with a `work`-role token from the Secret alicebench-worker-token and the server's CA from the
# ConfigMap alicebench-ca (key ca.crt). For one-off sweeps that should end by themselves, use
# ../sweep (an Indexed Job) instead (docs/scale-out.md, "Kubernetes").
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - deployment.yaml
