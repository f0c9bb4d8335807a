"""What a dashboard sees of each vehicle, local or from zenoh."""
