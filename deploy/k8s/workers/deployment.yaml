apiVersion: apps/v1
kind: Deployment
metadata:
  name: alicebench-worker
  labels:
    app.kubernetes.io/name: alicebench
    app.kubernetes.io/component: worker
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: alicebench
      app.kubernetes.io/component: worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: alicebench
        app.kubernetes.io/component: worker
    spec:
      # SIGTERM: the worker stops leasing, releases what it holds and exits 0; a task it was
      # running is issued to another worker (its lease is released, not left to expire).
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
            - --threads=2  # = the CPU request: one trial per core
            - --ca=/etc/alicebench/ca/ca.crt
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
