# The octofarm worker image. Built by docker/build-images.sh from a staged root
# file system (the release binary, the glibc pieces it loads, /etc/nsswitch.conf),
# so nothing is pulled: there is no base image.
#
# Configured by environment (the same names as the flags' env fallbacks):
#   OCTOFARM_MASTER   the master's URL (required), e.g. http://master:50051
#   OCTOFARM_THREADS  render threads, 0 = every core the container may use
#   OCTOFARM_NAME     name in job summaries; unset = the container's host name
FROM scratch
COPY rootfs/ /
USER 65534:65534
ENV OCTOFARM_THREADS=0
ENTRYPOINT ["/usr/local/bin/octofarm-worker"]
