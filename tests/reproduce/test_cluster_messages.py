"""What a cluster's refusal is told as: no token sent, or a token that is not the cluster's."""

from poil.reproduce.cluster import refused_token_message


def test_a_client_with_no_token_is_told_it_has_none():
    said = refused_token_message("127.0.0.1:6390", {"RAY_AUTH_MODE": "token"})
    assert said.startswith(
        "--address: the Ray cluster at 127.0.0.1:6390 wants a token and this client has none"
    )
    for var in ("RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH"):
        said = refused_token_message("h:1", {var: "x"})
        assert said.startswith("--address: the Ray cluster at h:1 refused this client's token")
    assert "has none" in refused_token_message("h:1", {"RAY_AUTH_TOKEN": ""})


def test_address_auto_is_probed_where_ray_would_connect(monkeypatch):
    import socket

    import pytest
    import ray._private.services as services

    from poil.reproduce import cluster

    if __import__("ray").is_initialized():
        pytest.skip("this process already joined a Ray cluster: connect() would keep it")
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(
        services, "get_ray_address_from_environment", lambda addr, tmp: f"127.0.0.1:{port}"
    )
    with pytest.raises(
        cluster.ClusterError, match=rf"no Ray cluster at auto \(auto found 127.0.0.1:{port}"
    ):
        cluster.connect("auto", 1)

    def nothing(addr, tmp):
        raise ConnectionError("Could not find any running Ray instance.")

    monkeypatch.setattr(services, "get_ray_address_from_environment", nothing)
    with pytest.raises(cluster.ClusterError, match="--address auto: no Ray cluster found"):
        cluster.connect("auto", 1)
