# A Kubernetes Indexed Job: pod K runs shard $JOB_COMPLETION_INDEX of TGM_SHARDS (keep TGM_SHARDS,
# completions and parallelism equal). The volume holds the recordings and the parts; then the
# merge, once the Job is complete:
#   kubectl apply -f examples/batch/kubernetes-job.yaml
#   kubectl wait --for=condition=complete --timeout=24h job/tgm-shards
#   kubectl run tgm-merge --rm -i --restart=Never --image=tgm \
#     --overrides="$(cat examples/batch/kubernetes-merge.json)"
apiVersion: batch/v1
kind: Job
metadata:
  name: tgm-shards
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimit: 4
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: tgm
          image: tgm
          env:
            - { name: TGM_SHARDS, value: "4" }
            - { name: TGM_INPUTS, value: /data/recordings }
            - { name: TGM_PARTS, value: /data/parts }
          # Exit code 3 (data lost or sessions left out) still wrote the part; merge reports it.
          command:
            - sh
            - -c
            - >-
              tgm convert "$TGM_INPUTS" --input-root "$TGM_INPUTS"
              --shard "$JOB_COMPLETION_INDEX/$TGM_SHARDS" --parts "$TGM_PARTS" --force
              || [ $? -eq 3 ]
          volumeMounts:
            - { name: data, mountPath: /data }
      volumes:
        - name: data
          persistentVolumeClaim: { claimName: tgm-data }
