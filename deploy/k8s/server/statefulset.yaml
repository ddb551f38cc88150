# One server pod with its SQLite database on a PersistentVolumeClaim. replicas must stay 1:
# the store has one writer, and two servers on one file would be two writers. A rescheduled pod
# gets the same claim back; jobs that were running resume from the trials stored
# (docs/storage.md); the workers' leases on the old pod expire and are issued again.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: alicebench-server
  labels:
    app.kubernetes.io/name: alicebench
    app.kubernetes.io/component: server
spec:
  serviceName: alicebench-server
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: alicebench
      app.kubernetes.io/component: server
  template:
    metadata:
      labels:
        app.kubernetes.io/name: alicebench
        app.kubernetes.io/component: server
    spec:
      # SIGTERM: NOT_SERVING, in-flight calls get shutdown_grace_ms (5 s), then the store closes.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001  # the alicebench user of deploy/Containerfile
        runAsGroup: 10001
        fsGroup: 10001    # the claim's files belong to that group
      containers:
        - name: server
          image: alicebench:0.1.0
          command: ["alicebench-server"]
          args:
            - --config=/etc/alicebench/server.toml
            - --tls-cert=/etc/alicebench/tls/tls.crt
            - --tls-key=/etc/alicebench/tls/tls.key
            - --tokens-file=/etc/alicebench/tokens/tokens
          ports:
            - name: grpc
              containerPort: 7340
          # The port accepts connections once the store is open and the server is SERVING.
          readinessProbe:
            tcpSocket: {port: grpc}
            periodSeconds: 5
          livenessProbe:
            tcpSocket: {port: grpc}
            initialDelaySeconds: 120  # an unclean shutdown's quick_check reads the whole file
            periodSeconds: 20
          resources:
            requests: {cpu: "1", memory: 1Gi}
            limits: {memory: 4Gi}
          volumeMounts:
            - {name: data, mountPath: /var/lib/alicebench}
            - {name: config, mountPath: /etc/alicebench/server.toml, subPath: server.toml, readOnly: true}
            - {name: tls, mountPath: /etc/alicebench/tls, readOnly: true}
            - {name: tokens, mountPath: /etc/alicebench/tokens, readOnly: true}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: ["ALL"]}
      volumes:
        - name: config
          configMap: {name: alicebench-server-config}
        - name: tls
          secret: {secretName: alicebench-tls, defaultMode: 0440}  # the key: never others (docs/security.md)
        - name: tokens
          secret: {secretName: alicebench-tokens, defaultMode: 0440}  # group-readable for fsGroup; never others (docs/security.md)
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests: {storage: 20Gi}
