"""The ``list`` / ``type`` / ``find`` verbs that ``./quad topic`` and ``./quad service`` share
(quad_bringup.cli.session): the same arguments for both, and what they print, on a given graph (no ROS)."""
from __future__ import annotations

import pytest

from quad_bringup.cli import service, topic
from quad_bringup.cli.session import hidden, print_names, print_of_type

GRAPH = [("/b_topic", ["std_msgs/msg/String"]), ("/a_topic", ["std_msgs/msg/Bool", "std_msgs/msg/String"]),
         ("/_hidden/x", ["std_msgs/msg/String"]), ("/ns/_y", ["std_srvs/srv/SetBool"])]


@pytest.mark.parametrize("mod, noun", [(topic, "topic"), (service, "service")])
def test_list_type_find_arguments_are_the_same_for_topics_and_services(mod, noun):
    a = mod.parser().parse_args(["list", "-t", "-c", f"--include-hidden-{noun}s"])
    assert a.show_types and getattr(a, f"count_{noun}s") and getattr(a, f"include_hidden_{noun}s")
    assert getattr(mod.parser().parse_args(["type", "/x"]), noun) == "/x"
    assert mod.parser().parse_args(["find", "pkg/T"]).type == "pkg/T"
    with pytest.raises(SystemExit):
        mod.parser().parse_args(["list", "--include-hidden-nodes"])


def test_list_prints_sorted_names_types_count_and_hides_hidden(capsys):
    a = topic.parser().parse_args(["list"])
    print_names(a, "topic", GRAPH)
    assert capsys.readouterr().out.splitlines() == ["/a_topic", "/b_topic"]
    a = topic.parser().parse_args(["list", "-t", "--include-hidden-topics"])
    print_names(a, "topic", GRAPH)
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "/_hidden/x [std_msgs/msg/String]" and len(out) == 4
    assert "/a_topic [std_msgs/msg/Bool, std_msgs/msg/String]" in out
    a = service.parser().parse_args(["list", "-c"])
    print_names(a, "service", GRAPH)
    assert capsys.readouterr().out == "2\n"


def test_find_takes_the_short_type_and_topics_skip_hidden_names(capsys):
    a = topic.parser().parse_args(["find", "std_msgs/String"])
    print_of_type(a, "msg", GRAPH, skip_hidden=True)
    assert capsys.readouterr().out.splitlines() == ["/a_topic", "/b_topic"]
    a = service.parser().parse_args(["find", "std_srvs/SetBool"])
    print_of_type(a, "srv", GRAPH, skip_hidden=False)
    assert capsys.readouterr().out.splitlines() == ["/ns/_y"]
    assert hidden("/ns/_y") and hidden("_a") and not hidden("/a/b_")
