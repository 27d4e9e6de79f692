# leader_elect on Kubernetes: a StatefulSet of members that find each other through a headless Service's
# DNS, each with the ID of its pod ordinal. Not run against a cluster here: see the README, "Run on
# Kubernetes". Build the image from the repository first (services/kubernetes/Dockerfile):
#   docker build -f services/kubernetes/Dockerfile -t leader-elect:0.1.0 .
#   kubectl apply -f services/kubernetes/leader-elect.yaml
---
# The members' own DNS: one A record per pod (ready or not: a starting member must be found to join)
# and one SRV record per pod for the port named "peer" (_peer._tcp.leader-elect-peers...).
apiVersion: v1
kind: Service
metadata:
  name: leader-elect-peers
  labels: {app.kubernetes.io/name: leader-elect}
spec:
  clusterIP: None
  publishNotReadyAddresses: true
  selector: {app.kubernetes.io/name: leader-elect}
  ports:
    - {name: peer, port: 7700, targetPort: peer, protocol: TCP}
    - {name: metrics, port: 9100, targetPort: metrics, protocol: TCP}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: leader-elect
  labels: {app.kubernetes.io/name: leader-elect}
spec:
  serviceName: leader-elect-peers
  replicas: 3
  podManagementPolicy: Parallel  # members join in any order; the lowest ID leads once it is up
  selector:
    matchLabels: {app.kubernetes.io/name: leader-elect}
  template:
    metadata:
      labels: {app.kubernetes.io/name: leader-elect}
    spec:
      terminationGracePeriodSeconds: 10  # SIGTERM: BYE to every neighbour, then exit 0
      containers:
        - name: member
          image: leader-elect:0.1.0
          # Pod leader-elect-N gets ID N + 1 (--id-offset 1): pod 0 leads while it is up.
          args:
            - member
            - --id-from-hostname
            - --bind
            - tcp://$(POD_IP):7700
            - --peers-dns
            - leader-elect-peers.$(POD_NAMESPACE).svc.cluster.local
            - --log-dir
            - /var/lib/leader-elect/logs
            - --run-id
            - cluster
            - --name
            - $(POD_NAME)
            - --log-max-bytes
            - 2G
            - --log-max-age
            - 48h
            - --metrics-port
            - "9100"
            - --metrics-host
            - 0.0.0.0
            - --log-format
            - json
          env:
            - name: POD_IP
              valueFrom: {fieldRef: {fieldPath: status.podIP}}
            - name: POD_NAME
              valueFrom: {fieldRef: {fieldPath: metadata.name}}
            - name: POD_NAMESPACE
              valueFrom: {fieldRef: {fieldPath: metadata.namespace}}
          ports:
            - {name: peer, containerPort: 7700, protocol: TCP}
            - {name: metrics, containerPort: 9100, protocol: TCP}
          # /healthz answers 200 while the member's loop runs, 503 once it has stalled.
          readinessProbe:
            httpGet: {path: /healthz, port: metrics}
            periodSeconds: 2
            failureThreshold: 2
          livenessProbe:
            httpGet: {path: /healthz, port: metrics}
            initialDelaySeconds: 10
            periodSeconds: 5
            failureThreshold: 3
          resources:
            requests: {cpu: 50m, memory: 96Mi}
            limits: {memory: 256Mi}
          volumeMounts:
            - {name: recordings, mountPath: /var/lib/leader-elect}
          securityContext:
            runAsNonRoot: true
            runAsUser: 10001
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
      securityContext:
        fsGroup: 10001
  volumeClaimTemplates:
    - metadata:
        name: recordings
      spec:
        accessModes: [ReadWriteOnce]
        resources:
          requests: {storage: 4Gi}  # above --log-max-bytes 2G: room for the file being written
---
# One member down at a time during drains and upgrades: the others keep electing.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: leader-elect
spec:
  maxUnavailable: 1
  selector:
    matchLabels: {app.kubernetes.io/name: leader-elect}
