# Everything long-lived: the server, the workers Deployment and the nightly regression CronJob.
#   kubectl apply -k deploy/k8s            # after making the three Secrets (docs/scale-out.md)
#   kubectl apply -k deploy/k8s/sweep      # a one-off sweep of workers that ends by itself
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - server
  - workers
  - regress-cronjob.yaml
