"""One module per `radswarm` verb; each defines `register(subparsers)`."""
