# A binpick job as a Kubernetes Indexed Job: one pod per shard (task.sh reads
# JOB_COMPLETION_INDEX and BINPICK_SHARDS), then finish.sh once, for example
# `kubectl exec` into a pod with the same volume, or a second Job:
#
#   kubectl apply -f scripts/cluster/k8s_job.yaml
#   kubectl wait --for=condition=complete job/binpick-heldout-seed5 --timeout=2h
#   scripts/cluster/finish.sh bench --config ... --seed 5 --out /data/heldout_seed5
#
# Edit before use: the image (one with binpick built at /binpick, on the
# Debian packages of scripts/setup.sh), the volume (a ReadWriteMany claim
# that every pod and the finishing step see), the job and its shard count,
# kept equal in `completions` and BINPICK_SHARDS. Not run here: this machine
# has no cluster.
apiVersion: batch/v1
kind: Job
metadata:
  name: binpick-heldout-seed5
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 8
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: binpick:latest
          workingDir: /binpick
          command:
            - scripts/cluster/task.sh
            - bench
            - --config
            - assets/experiments/paper_hex.yaml
            - --config
            - assets/experiments/paper_circular.yaml
            - --seed
            - "5"
            - --overlays
            - "0"
            - --out
            - /data/heldout_seed5
          env:
            - name: BINPICK_SHARDS
              value: "8"
          resources:
            requests:
              cpu: "2"
              memory: 1Gi  # one bench shard of the paper piles peaks at about 220 MB
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: binpick-data
