# interaug augment as a Kubernetes Indexed Job: one shard per pod.
#
#   kubectl apply -f docs/augment/indexed-job.yaml
#   kubectl wait --for=condition=complete job/interaug-augment --timeout=2h
#   # then, in any pod with the volume (or a second Job):
#   interaug augment merge /data/aug/shard-* --out /data/aug/all
#
# completions must equal SHARDS: the pod with JOB_COMPLETION_INDEX = K
# (0-based, set by Kubernetes in Indexed mode) runs shard K of SHARDS. A pod
# that is retried (backoffLimitPerIndex) resumes its shard: finished motions
# are skipped, and no file is left half-written.
#
# The image needs the interaug binary on its PATH (cargo build --release -p
# interaug-exporter; target/release/interaug) and the volume the blob, the
# spec and config.json.
apiVersion: batch/v1
kind: Job
metadata:
  name: interaug-augment
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  maxFailedIndexes: 8
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: augment
          image: registry.example.com/interaug:latest
          env:
            - name: SHARDS
              value: "8"
            - name: BLOB
              value: /data/small.postcard
            - name: SPEC
              value: /data/spec.toml
            - name: CONFIG
              value: /data/config.json
            - name: OUT_ROOT
              value: /data/aug
            - name: JOBS
              value: "4"
          command: ["sh", "-c"]
          args:
            - interaug augment "$BLOB" --spec "$SPEC" --config "$CONFIG" --format npy --shard-from-env "$SHARDS" --jobs "$JOBS" --out "$OUT_ROOT/shard-$JOB_COMPLETION_INDEX"
          resources:
            requests:
              cpu: "4"
              memory: 2Gi
            limits:
              memory: 2Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: interaug-data
