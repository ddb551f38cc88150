# A one-off sweep: N workers as an Indexed Job that ends by itself. Each pod exits 0 once the
# server has had no task for it for 60 s (--exit-when-idle), so the Job completes when the
# queue is drained. Scale with completions and parallelism (equal: every pod runs at once).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - job.yaml
