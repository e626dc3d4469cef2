"""Sub-commands of `drive`. Each module has `register(subparsers)` adding its commands, whose
handlers take the parsed args and return an exit status."""

from drive_core.commands import animate, convert, export
from drive_core.commands import dataset
from drive_core.commands import eval as eval_command
from drive_core.commands import importer
from drive_core.commands import render
from drive_core.commands import rig as rig_command
from drive_core.commands import train as train_command

COMMAND_MODULES = (render, convert, eval_command, dataset, importer, rig_command, animate, export, train_command)
