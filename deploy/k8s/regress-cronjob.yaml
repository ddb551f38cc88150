# The regression suite `paper` once a day at 02:00 UTC on Kubernetes: what
# deploy/systemd/alicebench-regress@.timer does on one host (docs/deploy.md, "Schedules").
# Each Job runs `alicebench regress run --suite paper --slot @daily` in the image of
# deploy/Containerfile; the client resolves @daily to the UTC day that contains the moment the
# pod runs, and the server keeps one run per (suite, slot), so a retried pod, a Job started late
# after a controller outage, or a second CronJob for the same suite gets that day's run back
# instead of starting another. For another suite, copy this file and change the two `paper`s.
apiVersion: batch/v1
kind: CronJob
metadata:
  name: alicebench-regress-paper
  labels:
    app.kubernetes.io/name: alicebench
    app.kubernetes.io/component: regress
spec:
  schedule: "0 2 * * *"
  # The schedule is UTC whatever the controller's zone (batch/v1 timeZone, Kubernetes >= 1.27),
  # so that 02:00 and the @daily slot are the same day.
  timeZone: "Etc/UTC"
  # Never two runs of the suite at once; a missed schedule (controller down, or the previous Job
  # still running) is started late if it is at most an hour late, which keeps it well inside
  # the UTC day of its trigger, the slot it resolves to (22 h from 02:00 to the day's end).
  concurrencyPolicy: Forbid
  startingDeadlineSeconds: 3600
  successfulJobsHistoryLimit: 3
  failedJobsHistoryLimit: 3
  jobTemplate:
    spec:
      # A retry names the same slot (same day), so it cannot start a second run.
      backoffLimit: 2
      template:
        metadata:
          labels:
            app.kubernetes.io/name: alicebench
            app.kubernetes.io/component: regress
        spec:
          restartPolicy: Never
          securityContext:
            runAsNonRoot: true
            runAsUser: 10001  # the alicebench user of deploy/Containerfile
            runAsGroup: 10001
            fsGroup: 10001  # the group of the mounted Secrets (mode 0440)
          containers:
            - name: regress
              image: alicebench:0.1.0
              command: ["alicebench", "regress", "run", "--suite", "paper", "--slot", "@daily"]
              env:
                - name: ALICEBENCH_SERVER
                  value: "alicebench-server:7340"  # the server's Service, HOST:PORT
                # TLS to the server and a `submit` token, read from files (docs/security.md).
                - name: ALICEBENCH_CA
                  value: /etc/alicebench/ca/ca.crt
                - name: ALICEBENCH_TOKEN_FILE
                  value: /etc/alicebench/token/token
              volumeMounts:
                - {name: ca, mountPath: /etc/alicebench/ca, readOnly: true}
                - {name: token, mountPath: /etc/alicebench/token, readOnly: true}
              resources:
                requests: {cpu: 100m, memory: 64Mi}
                limits: {memory: 256Mi}
              securityContext:
                allowPrivilegeEscalation: false
                readOnlyRootFilesystem: true
                capabilities: {drop: ["ALL"]}
          volumes:
            - name: ca
              configMap: {name: alicebench-ca}
            - name: token
              secret: {secretName: alicebench-submit-token, defaultMode: 0440}  # group-readable for fsGroup; never others (docs/security.md)
