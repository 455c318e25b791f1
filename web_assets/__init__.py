"""Static front-end assets served by the studio (css, svg, legends)."""
