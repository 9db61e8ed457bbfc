# egodrive study workers as a Kubernetes Indexed Job: 4 pods, each one `egodrive-hpo worker`
# with 2 trial slots on 1 GPU, sharing one PostgreSQL store (docs/cluster.md).
#
#   kubectl create secret generic egodrive-pg --from-literal=password='…'
#   kubectl apply -f examples/k8s/worker-job.yaml
#
# Pod 0 is given the study file, so it creates the study if nobody has; the others wait for it
# (--wait-s). Any pod may become the coordinator, and another takes over if it dies.
apiVersion: v1
kind: ConfigMap
metadata:
  name: egodrive-study
data:
  study.toml: |
    name = "paper"
    direction = "maximize"
    seed = 1
    workers = 2
    q = 4
    schedule = "batch"
    [budget]
    total = 400
    initial = 200
    [objective]
    kind = "ppo-trainer"
    preset = "paper"
---
apiVersion: batch/v1
kind: Job
metadata:
  name: egodrive-hpo-workers
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  # A pod that dies is replaced; its trials come back after the lease and are retried up to
  # --max-attempts times, so pod restarts are safe.
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: worker
          image: registry.example/egodrive:latest
          command: ["sh", "-c"]
          args:
            - |
              set -e
              if [ "$JOB_COMPLETION_INDEX" = "0" ]; then CONFIG="--config /etc/egodrive/study.toml"; fi
              exec egodrive-hpo worker --study paper --slots 2 --lease-s 300 --max-attempts 3 --quiet $CONFIG
          env:
            # No password in the URL: it comes from the secret as PGPASSWORD.
            - name: EGODRIVE_STORAGE
              value: postgres://hpo@postgres.default.svc:5432/studies
            - name: PGPASSWORD
              valueFrom:
                secretKeyRef:
                  name: egodrive-pg
                  key: password
            - name: RUST_LOG
              value: info
          workingDir: /runs
          resources:
            limits:
              nvidia.com/gpu: 1
              memory: 32Gi
            requests:
              cpu: "8"
          volumeMounts:
            - name: study
              mountPath: /etc/egodrive
            - name: runs
              mountPath: /runs
      volumes:
        - name: study
          configMap:
            name: egodrive-study
        - name: runs
          emptyDir: {}
