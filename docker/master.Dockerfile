# The octofarm master image. Built by docker/build-images.sh from a staged root
# file system (the release binary, the glibc pieces it loads, /etc/nsswitch.conf),
# so nothing is pulled: there is no base image.
FROM scratch
COPY rootfs/ /
# The data directory (finished images) must belong to the unprivileged user; a
# named volume mounted here starts as a copy of it, ownership included.
COPY --chown=65534:65534 data/ /data/
USER 65534:65534
WORKDIR /data
EXPOSE 50051
# No shell in the image: the binary checks the master's gRPC health service itself.
HEALTHCHECK --interval=3s --timeout=5s --start-period=2s --retries=3 \
    CMD ["/usr/local/bin/octofarm", "health", "--master", "http://127.0.0.1:50051", "--timeout", "3"]
ENTRYPOINT ["/usr/local/bin/octofarm"]
CMD ["serve", "--listen", "0.0.0.0:50051", "--data-dir", "/data"]
