"""The validator service (worker side): T_w, G_W, connectivity repair, components, route extraction."""
