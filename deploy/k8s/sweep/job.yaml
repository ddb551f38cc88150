apiVersion: batch/v1
kind: Job
metadata:
  name: alicebench-sweep-workers
  labels:
    app.kubernetes.io/name: alicebench
    app.kubernetes.io/component: worker
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  # A pod that dies (node lost, OOM) is replaced; its leases expire and its tasks are issued again.
  backoffLimit: 8
  template:
    metadata:
      labels:
        app.kubernetes.io/name: alicebench
        app.kubernetes.io/component: worker
    spec:
      restartPolicy: OnFailure
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001  # the group of the mounted Secrets (mode 0440)
      containers:
        - name: worker
          image: alicebench:0.1.0
          command: ["alicebench-worker"]
          args:
            - --server=alicebench-server:7340
            - --threads=2
            - --ca=/etc/alicebench/ca/ca.crt
            - --exit-when-idle=60
          env:
            - name: ALICEBENCH_TOKEN_FILE
              value: /etc/alicebench/token/token
          resources:
            requests: {cpu: "2", memory: 512Mi}
            limits: {memory: 2Gi}
          volumeMounts:
            - {name: ca, mountPath: /etc/alicebench/ca, readOnly: true}
            - {name: token, mountPath: /etc/alicebench/token, readOnly: true}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: ["ALL"]}
      volumes:
        - name: ca
          configMap: {name: alicebench-ca}  # kubectl create configmap alicebench-ca --from-file=ca.crt
        - name: token
          secret: {secretName: alicebench-worker-token, defaultMode: 0440}  # group-readable for fsGroup; never others (docs/security.md)
