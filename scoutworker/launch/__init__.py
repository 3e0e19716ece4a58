"""The launcher: manifests (:mod:`.manifest`), processes (:mod:`.launcher`), the secure profile's certificates and ACLs
(:mod:`.security`), two network namespaces for deployment tests (:mod:`.netns`)."""
