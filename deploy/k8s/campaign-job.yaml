# A marine-sitl campaign as a Kubernetes Indexed Job: each pod is one shard
# (JOB_COMPLETION_INDEX of `completions`), and `campaign run --shards` must equal
# `completions`. Results go to a volume every pod mounts; `campaign report` merges them when
# the Job is done (the report Job below, or `marine-sitl campaign report` wherever the volume
# is mounted). The image: see README.md beside this file.
apiVersion: batch/v1
kind: Job
metadata:
  name: marine-sitl-campaign
spec:
  completionMode: Indexed
  completions: 8          # shards: --shards below must say the same
  parallelism: 8          # pods at a time
  backoffLimit: 16        # a pod that dies is started again; it skips what its shard has
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: shard
          image: registry.example.org/marine-sitl-campaign:latest
          args: ["campaign", "run", "/campaigns/otter_sea_state_sweep.toml",
                 "--out", "/results/sweep", "--shards", "8", "-j", "1", "--quiet"]
          env:
            - name: ARDUPILOT_DIR
              value: /opt/ardupilot
          resources:
            requests: {cpu: "2", memory: 1Gi}
          volumeMounts:
            - {name: results, mountPath: /results}
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: marine-sitl-results   # ReadWriteMany: every pod writes its cases
---
# The report: apply it once the Job above has completed, e.g. after
#   kubectl wait --for=condition=complete job/marine-sitl-campaign --timeout=24h
apiVersion: batch/v1
kind: Job
metadata:
  name: marine-sitl-campaign-report
spec:
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: report
          image: registry.example.org/marine-sitl-campaign:latest
          args: ["campaign", "report", "/results/sweep"]
          volumeMounts:
            - {name: results, mountPath: /results}
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: marine-sitl-results
